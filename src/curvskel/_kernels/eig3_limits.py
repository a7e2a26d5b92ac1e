"""The two constants of the 3 x 3 eigen-solver, shared by the compiled one (:mod:`.eigen`) and its
numpy peer (:func:`.knn_numpy.eig3_rows`), which must branch alike to give the same bits."""

#: Jacobi sweeps for a 3x3 symmetric matrix; 4-5 reach float64 precision.
JACOBI_SWEEPS = 12
#: The closed form is used while both eigenvalue gaps are at least this fraction
#: of the eigenvalue spread p (its error is ~ eps p^2 / gap).
CLOSED_FORM_GAP = 1e-3
