"""The ``trihex`` command line (``trihex.cli.main:main``)."""
