"""One name: distribution, import package and command are all `neuralpd`; `neuralpd_cli` is a warning alias."""

import subprocess
import sys
from importlib import metadata

import pytest


def test_distribution_and_command_are_neuralpd():
    assert metadata.version("neuralpd") == __import__("neuralpd").__version__
    scripts = {ep.name: ep.value for ep in metadata.entry_points(group="console_scripts") if ep.dist.name == "neuralpd"}
    assert scripts == {"neuralpd": "neuralpd.cli:main"}


def _python(code: str, *flags: str):
    return subprocess.run([sys.executable, *flags, "-c", code], capture_output=True, text=True)


@pytest.mark.expensive
def test_old_import_name_warns_and_gives_the_same_objects():
    code = (
        "import warnings\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    from neuralpd_cli.spec.load import load_spec\n"
        "    import neuralpd_cli.controllers.registry as old\n"
        "import neuralpd.spec.load, neuralpd.controllers.registry as new, sys\n"
        "assert load_spec is neuralpd.spec.load.load_spec\n"
        "assert old.BY_KIND is new.BY_KIND\n"
        "assert not [m for m in sys.modules if m.startswith('neuralpd.') and m.count('neuralpd') > 1]\n"
        "print([str(x.message) for x in w if x.category is DeprecationWarning])\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert "neuralpd_cli is renamed neuralpd" in result.stdout


def test_old_import_name_fails_under_warnings_as_errors():
    result = _python("import neuralpd_cli", "-W", "error::DeprecationWarning")
    assert result.returncode != 0 and "renamed neuralpd" in result.stderr
