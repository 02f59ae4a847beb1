# A contact mode: three stance feet on three bars (the family plus its coparameters)
# and the swing foot.
Foothold[] stance            # three stance feet, leg order FL FR RL RR
string swing_leg
geometry_msgs/Point nominal_com   # m, nominal CoM of the mode
