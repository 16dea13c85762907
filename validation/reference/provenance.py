"""What the reference scripts beside this file share: the `generated` entry of a
reference JSON (which script, on which versions, when) and the writing of the file."""
import datetime
import json
import sys


def generated(script, versions):
    """The `generated` entry of the JSON that `script` (a file name beside this one)
    writes: script, Python, then `versions` (package -> version) in their order, date."""
    return {
        "script": f"validation/reference/{script}",
        "python": sys.version.split()[0],
        **versions,
        "date": datetime.date.today().isoformat(),
    }


def write(out, doc):
    """Writes `doc` to `out` (indent 1, final newline) and says so."""
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")
