"""
Fleet analysis: ``tractor-pitch batch``, analyze over many recordings on Dask.

The package sits at the command line's level (it runs analyze's function on every
recording): :mod:`.inputs` finds the recordings and their configs, :mod:`.analyze_adapter`
is the one place that calls analyze, :mod:`.task` is what a Dask worker runs for one
recording, :mod:`.store` owns the files of the output folder (atomic writes), :mod:`.cluster`
the Dask client and the bounded submission window, :mod:`.summary` the fleet plots.
"""
