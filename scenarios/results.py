"""JSON-safe conversion and atomic writing of results files."""

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["to_jsonable", "write_json_atomic", "write_text_atomic", "write_bytes_atomic",
           "fmt_value", "fmt_to_accuracy"]


def fmt_value(v, spec=".6g"):
    """Format a results value for text: None -> "n/a", bools -> yes/no, floats by ``spec``."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def fmt_to_accuracy(v, relative_accuracy, most=10):
    """``v`` with as many significant digits as a relative accuracy ``relative_accuracy``
    supports (at most ``most``, at least 2): a digit beyond its accuracy is not printed.
    None (no estimate) prints ``most`` digits."""
    if v is None:
        return "n/a"
    digits = most
    if relative_accuracy is not None and relative_accuracy > 0:
        digits = int(min(most, max(2, math.floor(-math.log10(relative_accuracy)))))
    return format(float(v), f".{digits}g")


def to_jsonable(obj):
    """Convert numpy scalars/arrays and non-finite floats (-> None) for JSON."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, complex):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    return obj


def write_bytes_atomic(path, data):
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text):
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path, obj):
    write_text_atomic(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")
