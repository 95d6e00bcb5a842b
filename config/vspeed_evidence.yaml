# vspeed_ros: the motion-evidence segmentation, on top of vspeed.yaml (docs/motion.md):
#
#   estimate clip.mp4 --params config/vspeed_evidence.yaml
#   ros2 run vspeed_ros pipeline --ros-args --params-file config/vspeed.yaml \
#       --params-file config/vspeed_evidence.yaml -p source:=rtsp://...
#
# Camera-motion compensation, per-pixel noise, background-model shapes confirmed by
# flow: on the real clips of bench/real.py it finds far more vehicles than the seed's
# threshold (README, "Real footage"); on the dissertation's toy replicas it is less
# accurate, which is why it is not the default yet.
/**:
  ros__parameters:
    segmentation:
      mode: evidence
