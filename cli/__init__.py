"""The ``ddr-replay`` command line: parse, call one ``ddr_replay.pipeline`` function, render, exit."""
