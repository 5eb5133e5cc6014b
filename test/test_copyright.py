"""
The license: LICENSE holds the Apache License 2.0 that package.xml and setup.py declare.

The package's sources carry no per-file header: the license is the LICENSE file at the
package's root (installed to share/ beside package.xml). Where ``ament_copyright`` is
installed (the ROS route: ``test_depend`` in package.xml) it checks that file as well; it is
not on PyPI, so here the check below, which compares the file with the license's text, is
the one that runs.
"""

import hashlib
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

APACHE_2_0_SHA256 = 'cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30'
"""sha256 of the Apache License 2.0 text as apache.org publishes it (LICENSE-2.0.txt; also
Debian's /usr/share/common-licenses/Apache-2.0 and the LICENSE of colcon-core)."""


def _words(text: str) -> list[str]:
    return re.findall(r'\S+', text)


def test_license_is_the_full_apache_2_0_text():
    text = (ROOT / 'LICENSE').read_text(encoding='utf-8')
    assert hashlib.sha256(text.encode()).hexdigest() == APACHE_2_0_SHA256
    words = _words(text)
    assert words[:5] == ['Apache', 'License', 'Version', '2.0,', 'January']
    assert 'END OF TERMS AND CONDITIONS' in text and 'APPENDIX' in text


def test_package_xml_and_setup_py_declare_the_license_of_the_file():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert [e.text for e in root.findall('license')] == ['Apache-2.0']
    assert "license='Apache-2.0'" in (ROOT / 'setup.py').read_text()
    test_depends = {e.text for e in root.findall('test_depend')}
    assert 'ament_copyright' in test_depends


def test_no_source_file_claims_another_license():
    pattern = re.compile(r'SPDX-License-Identifier:\s*(\S+)|Licensed under the (.+?License)')
    for path in sorted(ROOT.glob('**/*.py')):
        if {'.venv', 'build', 'install'} & set(path.parts) or path == Path(__file__).resolve():
            continue
        head = path.read_text(encoding='utf-8', errors='replace')[:2000]
        for match in pattern.finditer(head):
            spdx, named = match.groups()
            assert spdx in (None, 'Apache-2.0') and named in (None, 'Apache License'), path


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    main = pytest.importorskip('ament_copyright.main',
                               reason='ament_copyright is not on PyPI (the ROS route has it)').main
    assert main(argv=[str(ROOT / 'LICENSE')]) == 0, 'ament_copyright found errors'
