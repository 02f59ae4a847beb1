# Realistic profile, controller: only what differs from config/params/controller.yaml.
/**:
  ros__parameters:
    wbc:
      rolling_contact: true       # a stance foot's contact point stands still, its sphere rolls
    estimator:
      rolling_contact: true
