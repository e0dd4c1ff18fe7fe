"""gridfuse vision plugin: a camera with grid-encoded structured light as a logical range
sensor, and pose-indexed snapshots (thesis 3.4.1, 3.4.6, fig. 3.38). See README.md."""
