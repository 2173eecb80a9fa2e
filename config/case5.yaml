# Table II, case 5 (Ioi et al.): mass properties at the 150 mm fork height.
#   ros2 run caster_sim sim_node --ros-args --params-file config/case5.yaml
# Every other parameter keeps its default (Table I / Table III, see defaults.yaml; list
# this file after defaults.yaml when giving both). An explicit `-p` after the file wins.
/**:
  ros__parameters:
    case: 5                     # Table II row
    eccentric_length: 0.040     # r_a + r_p, swivel axis A to contact point P [m]
    r_a: 0.01672                # swivel axis A to mass centre C [m]
    I_C: 0.0004908              # yaw moment of inertia about C [kg m^2]
