"""The fault matrix of the drilling job (issue 19) on the fake cell: :mod:`.matrix` (the states, the
faults and the table of what must follow), :mod:`.rig` (one fake cell and daemon kept up across cells),
:mod:`.run` (one cell), :mod:`.truth` (the fakes' ground truth and the tool rules checked on it)."""
