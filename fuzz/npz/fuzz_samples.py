"""Fuzz target `npz`: the training script's samples loader
(`scripts/pkvnet/data.py`, `load`) on arbitrary bytes, with atheris.

A `SamplesError` is the loader refusing the input; any other exception, a
hang or an oversized allocation is a finding. Run by `scripts/fuzz.sh npz`:

    python fuzz/npz/fuzz_samples.py CORPUS_DIR... [libFuzzer flags]
    python fuzz/npz/fuzz_samples.py --replay DIR...   (each file once)
"""

import os
import sys
import tempfile
import zipfile

import numpy as np
import torch  # noqa: F401  (imported before instrumenting: only the reader is)

REPLAY = sys.argv[1:2] == ["--replay"]

if REPLAY:
    from pkvnet import data
else:
    import atheris

    with atheris.instrument_imports(include=["pkvnet"]):
        from pkvnet import data

    # The parsers under the loader: the zip directory and the .npy header.
    for function in (
        zipfile.ZipFile._RealGetContents,
        zipfile.ZipFile.open,
        np.lib.format.read_magic,
        np.lib.format.read_array_header_1_0,
        np.lib.format.read_array_header_2_0,
        np.lib.format.read_array,
    ):
        atheris.instrument_func(function)

WORK = tempfile.mkdtemp(prefix="posebench-fuzz-npz-")
PATH = os.path.join(WORK, "samples.npz")


def test_one_input(payload: bytes) -> None:
    with open(PATH, "wb") as f:
        f.write(payload)
    try:
        data.load(PATH)
    except data.SamplesError:
        pass


def replay(folders: list) -> None:
    """Runs every file of `folders` through the target once, without atheris
    (tests/suite/fuzz_corpus.rs replays the corpus and the findings so)."""
    count = 0
    for folder in folders:
        for name in sorted(os.listdir(folder)):
            with open(os.path.join(folder, name), "rb") as f:
                test_one_input(f.read())
            count += 1
    print(f"replayed {count} inputs")


if __name__ == "__main__":
    if REPLAY:
        replay(sys.argv[2:])
    else:
        atheris.Setup(sys.argv, test_one_input)
        atheris.Fuzz()
