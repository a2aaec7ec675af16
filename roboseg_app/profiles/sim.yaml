# The simulated cell (MuJoCo digital twin): the default profile.
profile: sim
