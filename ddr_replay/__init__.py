"""ddr-replay: offline replay of differential-drive robot logs.

The stages follow the data: ``logs`` (read and decode) -> ``estimation`` -> ``control`` -> ``metrics``
-> ``viz``. ``pipeline`` holds one library function per command; the CLI in ``cli/`` is a thin shell
around it. Importing this package does no work.
"""

__version__ = "0.1.0"
