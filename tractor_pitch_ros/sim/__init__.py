"""Truth-model tractor simulator: driveline, tyres, loads, pitch; sensors; manoeuvres."""
