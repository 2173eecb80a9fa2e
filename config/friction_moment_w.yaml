# The second reading of the Coulomb moment about the swivel axis, eq. (1): N_W = W, i.e. a
# moment mu_theta * W [N m] (74 mN m with Table III's mu_theta), instead of this project's
# default N_W = W * l_N with the bearing's friction radius l_N = 15 mm (1.1 mN m); see
# docs/model.md, "Friction about the swivel axis", and docs/reproduction.md for both.
#   ros2 run caster_sim sim_node --ros-args --params-file config/defaults.yaml \
#       --params-file config/case4.yaml --params-file config/friction_moment_w.yaml
# Offline: caster-bench simulate --case 4 --speed 6 --set l_N=1.0
/**:
  ros__parameters:
    l_N: 1.0                    # N_W = W * 1 m = W: the moment is mu_theta W [N m]
