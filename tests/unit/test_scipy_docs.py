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
mod = sys.modules["{ARRAY_API_MODULE}"]
doc = scipy.signal.welch.__doc__
print(json.dumps({{"loaded_early": loaded_early, "note": "{NOTE}" in doc,
    "doc_start": doc.splitlines()[0], "function_doc": mod.FunctionDoc.__module__,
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


def test_import_pipeline_first_skips_the_notes_and_loads_no_scipy() -> None:
    plain = _probe("pass")
    patched = _probe("import pipeline")
    assert plain["note"] is True, "this scipy writes no notes: the module has nothing to do"
    assert plain["function_doc"] != "pipeline.scipy_docs"
    assert patched["loaded_early"] is False  # import pipeline stays cheap
    assert patched["note"] is False
    assert patched["function_doc"] == "pipeline.scipy_docs"
    # the docstring is scipy's (numpydoc would re-indent it); the finder left
    # sys.meta_path once used
    assert patched["doc_start"] == plain["doc_start"]
    assert "pipeline.scipy_docs" not in patched["finders"]


def test_install_after_scipy_is_loaded_patches_the_loaded_module() -> None:
    late = _probe("import scipy._lib._array_api; import pipeline")
    assert late["function_doc"] == "pipeline.scipy_docs"
    assert late["note"] is False  # scipy.signal was imported after pipeline
