"""The ``uav-hier`` command line."""
