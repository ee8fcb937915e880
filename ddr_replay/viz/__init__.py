"""Visualization: the only importer of rerun (the recording and its blueprint) and of matplotlib
(static figures for papers). Both take a ``Scene``: arrays the pipeline gathered, nothing read here."""
