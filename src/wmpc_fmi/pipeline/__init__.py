"""From a vehicle to its artefacts: the pipeline runner (:mod:`~wmpc_fmi.pipeline.runner`), the check that a
set of artefacts belongs together (:mod:`~wmpc_fmi.pipeline.verify`) and the report. Sits above the layers it
drives (mobo, rl, export) and below the command line."""
