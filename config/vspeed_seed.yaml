# vspeed_ros: the dissertation's method, on top of vspeed.yaml (docs/motion.md):
#
#   estimate clip.mp4 --params config/vspeed_seed.yaml
#   ros2 run vspeed_ros pipeline --ros-args --params-file config/vspeed.yaml \
#       --params-file config/vspeed_seed.yaml -p source:=video.avi
#
# The motion mask as the dissertation made it: |V|^2 thresholded at a multiple of
# its running mean, then the median filter and the morphology (segmentation.mode
# seed); every track gets its id after tracking.min_hits frames, partly seen or
# not, moving or not. It suits the clean, noise-free scenes that method was made
# for; on a real camera the default (evidence) finds far more vehicles (README,
# "Real footage").
/**:
  ros__parameters:
    segmentation:
      mode: seed
    tracking:
      confirm_whole: false
      confirm_travel: 0.0
