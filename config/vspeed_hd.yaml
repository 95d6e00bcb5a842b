# vspeed_ros: overrides for a 1280x720 camera at 25 fps on a small machine (2 cores),
# on top of vspeed.yaml:
#
#   ros2 run vspeed_ros pipeline --ros-args --params-file config/vspeed.yaml \
#       --params-file config/vspeed_hd.yaml -p source:=rtsp://...
#
# Measured on 2 shared cores (docs/graph.md, "HD at full resolution"): `pipeline` with
# these settings 24.5-25.1 frames/s, 0-4 of 200 frames lost, against 19-23 frames/s at
# the defaults; the hd scene's mean speed error 2.80 km/h against 2.12 km/h.
/**:
  ros__parameters:
    qos:
      # A 1280x720 32FC2 flow is 7.4 MB: deeper reliable queues fill the 64 MB
      # shared-memory segment of config/fastdds_profile.xml and stall the publishers.
      depth: 5
    flow:
      hs_pyramid:
        # Jacobi sweeps on the finest level (10 by default), a quarter of the flow time.
        iterations: 5
