"""ip3d: the command line that ties the packages together (``ip3d --help``)."""
