"""The ``ident`` command line (:mod:`ident.cli.main`).

A command's process runs each BLAS library on one thread, set here, before any module of the
command loads numpy: every fit already runs on one BLAS thread
(:func:`ident._parallel._on_one_blas_thread`), and OpenBLAS's own threads, started when numpy
and scipy load their two copies of it, spin after each of the process's BLAS calls. Measured on
``ident fit --all`` (2 cores, AMD EPYC), 10 runs alternating: the imports took 0.67 s of CPU
against 1.15 s, and the command 4.67 s of CPU (median; 4.34–5.36) against 5.00 s (4.59–6.16),
with the same files and wall time. A user's own ``OPENBLAS_NUM_THREADS`` or ``MKL_NUM_THREADS``
is kept. Set by the command line only: a library that changed its host's threads would change
every other library's too.
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
