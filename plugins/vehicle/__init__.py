"""The thesis's car-like vehicle (3.4.1-3.4.2, Appendix B DRIVING.C): bicycle kinematics,
the LAB-PC drive interface with the DRIVING.C operator logic, a simulated drive, the
``car_like`` simulated vehicle and its route sources. See ``README.md`` here."""
