# vspeed_ros: overrides for a 1280x720 camera at 25 fps, on top of vspeed.yaml:
#
#   ros2 run vspeed_ros pipeline --ros-args --params-file config/vspeed.yaml \
#       --params-file config/vspeed_hd.yaml -p source:=rtsp://...
#
# Measured on 2 shared cores (docs/graph.md, "HD at full resolution and default
# settings"): with the seed segmentation the four separate processes kept up, 25.1
# frames/s with no frame of ~200 lost; with the motion evidence (the default since) they
# do not (15.5 frames/s; docs/graph.md, "HD in separate processes"). `pipeline` does all
# four nodes' work on one core: on a busy machine add -p flow.hs_pyramid.threads:=2 there
# (the kernels then use a second core; not in separate processes, where flow_node
# would take the other nodes' core).
/**:
  ros__parameters:
    qos:
      # A 1280x720 32FC2 flow is 7.4 MB: deeper reliable queues fill the 64 MB
      # shared-memory segment of config/fastdds_profile.xml and stall the publishers.
      depth: 5
