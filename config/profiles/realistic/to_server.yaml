# Realistic profile, TO: only what differs from config/params/to_server.yaml.
/**:
  ros__parameters:
    max_stance_roll_m: 0.005      # a standing ball foot rolls at most this far across its bar per transition
