"""Device drivers: for each device a codec that does no I/O and a driver that moves bytes
between a link and that codec."""
