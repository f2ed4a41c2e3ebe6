"""The thread pin every solver process starts with.

Threaded BLAS splits its reductions (dot products, matrix products) by thread, so the last bits of a
result follow the thread count. The field's energy only moves at round-off, but the hex stage's
rounding and judging sit on thresholds: on two threads a HexMe cylinder (s15u) lost its valid verdict
that it has on one. Every process the project starts (the CLI, the add-on's worker, batch workers,
benchmark children) therefore runs with one BLAS thread. The variables only act if set before numpy
is first imported.
"""

#: environment variables that pin OpenBLAS, MKL and OpenMP to one thread
ONE_BLAS_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
