"""Studies: grids of runs on Dask (``sweep``), and the reports that rebuild the paper's tables,
figures and claims from them (``report``, ``claims``). A program of its own beside the evolver;
it drives the evolver's runs and never imports the viewer."""
