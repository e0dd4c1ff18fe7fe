"""Wheel (incremental) and steering (absolute potentiometer) encoders and the ``odometry``
logical sensor that dead-reckons the vehicle pose from them (thesis 3.4.1-3.4.2)."""
