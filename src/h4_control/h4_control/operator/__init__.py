"""The operator side: the ``h4`` command line and the web panel."""
