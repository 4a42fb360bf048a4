"""The ``clogkit`` command line: a thin layer over the library, holding no physics."""
