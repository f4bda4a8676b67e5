"""dsest.ingest.readers: hardware-log readers (CSV, MCAP, MATLAB, ROS bags) behind a factory.

One module per log format, each with a ``read(path, source)`` function;
:mod:`dsest.ingest.readers.registry` maps format names to them (:func:`reader_for`) and
imports a reader only when its format is read.
"""
