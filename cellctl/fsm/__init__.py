"""The cell's logic: the statechart (:mod:`.chart`), the jobs it runs (:mod:`.job`), the controller
that binds them to the devices (:mod:`.controller`)."""
