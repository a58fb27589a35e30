"""Executes a notebook (ctest python.notebook): every cell must run without an
error, within the timeout. Debian's python3-nbconvert and python3-ipykernel."""
import sys

import nbformat
from nbconvert.preprocessors import ExecutePreprocessor

path = sys.argv[1]
nb = nbformat.read(path, as_version=4)
ExecutePreprocessor(timeout=300, kernel_name="python3").preprocess(nb, {"metadata": {"path": "."}})
outputs = sum(len(c.get("outputs", [])) for c in nb.cells if c.cell_type == "code")
images = sum(1 for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
             if "image/png" in o.get("data", {}))
print(f"{path}: {len(nb.cells)} cells run, {outputs} outputs, {images} pictures")
if images < 3:
    sys.exit(f"{path}: expected at least 3 pictures, got {images}")
