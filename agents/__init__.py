"""Decision makers for crowdnav-gym: ORCA, CADRL and SA-CADRL policies, and training."""
