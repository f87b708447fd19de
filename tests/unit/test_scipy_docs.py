"""pipeline.scipy_docs: scipy imported without its array-API docstring notes."""

from __future__ import annotations

import json
import subprocess
import sys

from pipeline.scipy_docs import ARRAY_API_MODULE, PlainDoc

NOTE = "Array API Standard Support"

#: In a fresh interpreter: whether scipy was loaded by ``import pipeline``, then what
#: scipy.signal.welch's docstring holds and which FunctionDoc the decorator called.
PROBE = f"""
import json, sys
{{first}}
loaded_early = "scipy" in sys.modules
import scipy.signal
mod = sys.modules.get("{ARRAY_API_MODULE}")
doc = scipy.signal.welch.__doc__
print(json.dumps({{"loaded_early": loaded_early, "note": "{NOTE}" in doc,
    "doc_start": doc.splitlines()[0],
    "function_doc": getattr(getattr(mod, "FunctionDoc", None), "__module__", None),
    "finders": [type(f).__module__ for f in sys.meta_path]}}))
"""


def _probe(first: str) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE.replace("{first}", first)],
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_plain_doc_gives_the_docstring_back_as_the_decorator_reads_it() -> None:
    def f() -> None:
        """Line one.

        More."""

    doc = PlainDoc(f)
    doc["Notes"].append("a note")
    # xp_capabilities: str(doc).split("\n", 1)[1].lstrip(" \n")
    assert str(doc).split("\n", 1)[1].lstrip(" \n") == f.__doc__
    assert str(PlainDoc(lambda: None)).split("\n", 1)[1] == ""


#: The command's start, its help asked for (printed to a buffer): what ``shaketable``
#: does before any stage is imported.
COMMAND_START = """
import contextlib, io
import pipeline.cli as cli
with contextlib.redirect_stdout(io.StringIO()):
    try:
        cli.main(["--help"])
    except SystemExit:
        pass
"""


def test_the_command_skips_the_notes_and_a_library_import_does_not() -> None:
    plain = _probe("pass")
    library = _probe("import pipeline")
    command = _probe(COMMAND_START)
    # a user's ``import pipeline`` leaves scipy as it is, and loads no scipy
    assert library["loaded_early"] is False
    assert library["note"] == plain["note"]
    assert library["function_doc"] == plain["function_doc"]
    # the command's process: scipy's docstrings without the notes (a scipy that writes
    # none has nothing to patch: its docstrings stay as they are)
    assert command["loaded_early"] is False  # the command's start loads no scipy either
    assert command["note"] is False
    if plain["note"]:
        assert command["function_doc"] == "pipeline.scipy_docs"
    # the docstring is scipy's (numpydoc would re-indent it); the finder left
    # sys.meta_path once used
    assert command["doc_start"] == plain["doc_start"]
    assert "pipeline.scipy_docs" not in command["finders"]


def test_install_after_scipy_is_loaded_patches_the_loaded_module() -> None:
    late = _probe(
        "import scipy._lib._array_api\nfrom pipeline.scipy_docs import install\ninstall()"
    )
    plain = _probe("pass")
    if plain["function_doc"] is not None:
        assert late["function_doc"] == "pipeline.scipy_docs"
    assert late["note"] is False  # scipy.signal was imported after install()
