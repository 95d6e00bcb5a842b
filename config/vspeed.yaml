# vspeed_ros: every parameter of every node with its default (ros__parameters layout).
#
#   ros2 run vspeed_ros flow_node --ros-args --params-file config/vspeed.yaml
#   estimate clip.mp4 --params config/vspeed.yaml   (reads the pipeline groups)
#
# "/**" applies to every node, "/**/flow_node" to flow_node in any namespace, so the
# file serves one camera or many (multi_camera.launch.py). Floats must keep their
# decimal point (1.0, not 1): ROS refuses an integer for a double parameter.
# Offline replay: set qos.reliability to reliable and qos.depth to tens of frames.
# Precedence (rcl): a section naming the node beats "/**"; among equals the later
# file or -p wins. Override pipeline parameters in a copy of this file, or with
# -p NODE:name:=value (NODE = flow_node, ...; without a namespace).

# Shared by every node, and the inputs and outputs a launch file sets (source,
# calibration, report): a node ignores the parameters it does not declare.
/**:
  ros__parameters:
    qos:
      # Reliability of camera-rate topics: best_effort (sensor data, the default for live cameras)
      # or reliable (offline replay: no frame lost). One of: best_effort, reliable. Read-only.
      reliability: best_effort
      # History depth (keep last) of camera-rate topics; use tens of frames with reliable replay.
      # Range [1, 10000]. Read-only.
      depth: 5
      # Durability of the topics between the nodes: volatile (live cameras) or transient_local
      # (offline replay: a link that matches late still gets the first qos.depth messages).
      # One of: volatile, transient_local. Read-only.
      durability: volatile
    diagnostics:
      # Period of the /diagnostics status, in seconds. Range [0.05, 3600]. Read-only.
      period_s: 1.0
    # Input images (frames) declaring more pixels (width*height) are dropped and counted before
    # any allocation. Range [1, 1099511627776]. Read-only.
    max_pixels: 50000000
    wait_for_subscribers:
      # flow_node, blob_node: subscribe to the input only once the main output (flow_node: flow,
      # blob_node: blobs) has a matched subscriber, so that in a graph started at once no frame
      # is lost between the nodes (vspeed.launch.py sets it; the intake then waits for the whole
      # chain). Read-only.
      output: false
    # What to read: a video file; an image directory or glob; a V4L2 device (0 or /dev/video0); an
    # rtsp:// or http:// URL; or topic:NAME to republish a sensor_msgs/Image topic (CompressedImage
    # when NAME ends in "compressed"). Read-only.
    source: ''
    # Calibration YAML (DESIGN.md format): intake_node publishes camera_info from it, speed_node
    # maps the image to the road with it; empty: uncalibrated camera_info, speeds in pixels
    # (px/s). Read-only.
    calibration_path: ''
    report:
      # JSON report rewritten on each finished vehicle and on shutdown; empty: no report file.
      # Read-only.
      path: ''
      # Replace report files (JSON, CSV) that exist and were not written by this node; false:
      # refuse to start. Read-only.
      overwrite: false
      # Also write the per-vehicle CSV beside the JSON (same name, .csv). Read-only.
      csv: true
      # Vehicles per report JSON: when report.json holds this many it is renamed report-0001.json
      # (then -0002...) and a new report.json starts, so memory and rewrite time stay bounded on
      # long runs; the CSV is appended, all vehicles in one file. Range [1, 1000000]. Read-only.
      max_vehicles: 200
      # The "source" recorded in the report; empty: the blobs topic name. Read-only.
      source: ''

/**/intake_node:
  ros__parameters:
    # Playback rate of files and folders: 1.0 = the file's own rate, 2.0 = twice as fast, 0 = as
    # fast as the subscribers take frames (reliable QoS). Range [0, 1000].
    rate: 1.0
    # Start a file or folder again after its last frame. Read-only.
    loop: false
    # Index of the first frame of a file or folder. Range [0, 2147483647]. Read-only.
    start_frame: 0
    # Stop before this frame index (exclusive); -1 = to the end. Range [-1, 2147483647]. Read-only.
    end_frame: -1
    # Frame rate of an image folder (0 = 30), or to override a video header (0 = the header's).
    # Range [0, 1000]. Read-only.
    fps: 0.0
    # Resize to this width in pixels (0 = keep, or follow height). Range [0, 16384].
    width: 0
    # Resize to this height in pixels (0 = keep, or follow width). Range [0, 16384].
    height: 0
    # Publish mono8 instead of bgr8.
    grayscale: false
    # header.frame_id of image_raw and camera_info.
    frame_id: camera
    # Exit (status 0) after the last frame of a file (a file that fails, its decoder
    # crashed, ends the node with status 1 either way). Read-only.
    exit_when_done: false
    # Stream open timeout in seconds. Range [0.1, 600]. Read-only.
    open_timeout_s: 5.0
    # Stream read timeout in seconds; a stream that stays silent longer is reconnected (with
    # exponential backoff). Range [0.1, 600]. Read-only.
    read_timeout_s: 5.0
    wait_for_subscribers:
      # Hold the first frame until image_raw has wait_for_subscribers.count matched subscribers, so
      # nodes started at the same time lose no frame: always, never, or auto (files, folders and
      # topic: sources such as a bag replay wait; V4L2 devices and streams do not). One of: auto,
      # always, never. Read-only.
      mode: auto
      # Matched image_raw subscribers to wait for (vspeed.launch.py: 3, flow_node, blob_node and
      # speed_node).
      # Range [1, 1000]. Read-only.
      count: 1
      # Start anyway, with a warning, after waiting this many seconds; 0: wait as long as it takes.
      # Range [0, 86400]. Read-only.
      timeout_s: 60.0
    # Decoder of video files and streams, run in a child process so a crash on a bad input ends
    # the file or reconnects the stream instead of the node: pyav (PyAV) or opencv
    # (cv2.VideoCapture, the fallback). Devices and image folders are read by OpenCV. One of:
    # pyav, opencv. Read-only.
    decoder: pyav
    # Transport of rtsp:// streams read with pyav: tcp, udp or auto. One of: tcp, udp, auto.
    # Read-only.
    rtsp_transport: tcp

/**/flow_node:
  ros__parameters:
    flow:
      # Optical flow method between consecutive frames; its options are flow.<method>.<option>. One
      # of: hs, hs_pyramid, lk, lk_pyramid, farneback, dis.
      method: hs_pyramid
      # Compute the flow on the frames downscaled by this factor (0.5 halves each side), then
      # upsample it to full size in full-resolution px/frame; 1: off. Range [0.1, 1].
      scale: 1.0
      hs:
        # hs flow: smoothness weight. Range [1e-06, 10].
        alpha: 0.02
        # hs flow: Jacobi iterations. Range [1, 100000].
        iterations: 100
        # hs flow: start from the previous frame's flow.
        warm_start: false
        # hs flow: numba threads of the Jacobi and coefficient kernels, rows split over them (1: the
        # serial kernels, 0: all cores). Range [0, 256].
        threads: 1
      hs_pyramid:
        # hs_pyramid flow: smoothness weight. Range [1e-06, 10].
        alpha: 0.04
        # hs_pyramid flow: smoothness weight of the finest level(s) (0: alpha). Range [0, 10].
        fine_alpha: 0.0
        # hs_pyramid flow: number of finest levels that use fine_alpha. Range [1, 10].
        fine_levels: 1
        # hs_pyramid flow: edge scale of the smoothness weight exp(-|grad I|^2 / sigma^2),
        # intensity 0..1 per px (0: off). Range [0, 10].
        edge_sigma: 0.0
        # hs_pyramid flow: Jacobi iterations per warp, finest level. Range [1, 100000].
        iterations: 10
        # hs_pyramid flow: finest level solved by red-black SOR with this relaxation factor instead
        # of Jacobi (0: Jacobi; 1: Gauss-Seidel; 1.5-1.9 needs a fraction of the iterations; not
        # with edge_sigma). Range [0, 1.99].
        fine_sor_omega: 0.0
        # hs_pyramid flow: Jacobi iterations per warp, coarser levels. Range [1, 100000].
        coarse_iterations: 20
        # hs_pyramid flow: pyramid levels. Range [1, 10].
        levels: 4
        # hs_pyramid flow: warps per level. Range [1, 20].
        warps: 1
        # hs_pyramid flow: median filter of the flow after each warp, 3 or 5 px (0: off). Range [0,
        # 5].
        median: 3
        # hs_pyramid flow: start from the previous frame's flow.
        warm_start: true
        # hs_pyramid flow: numba threads of the Jacobi and coefficient kernels, rows split over them (1: the
        # serial kernels, 0: all cores). Range [0, 256].
        threads: 1
      lk:
        # lk flow: window side m, px (odd). Range [3, 101].
        window: 15
        # lk flow: Gaussian weight sigma, px. Range [0.3, 50].
        sigma: 3.0
        # lk flow: structure-tensor conditioning threshold. Range [0, 1].
        min_eigenvalue: 0.0001
        # lk flow: refinements per level. Range [1, 20].
        warps: 3
        # lk flow: start from the previous frame's flow.
        warm_start: false
      lk_pyramid:
        # lk_pyramid flow: window side m, px (odd). Range [3, 101].
        window: 15
        # lk_pyramid flow: Gaussian weight sigma, px. Range [0.3, 50].
        sigma: 3.0
        # lk_pyramid flow: structure-tensor conditioning threshold. Range [0, 1].
        min_eigenvalue: 0.0001
        # lk_pyramid flow: refinements per level. Range [1, 20].
        warps: 3
        # lk_pyramid flow: start from the previous frame's flow.
        warm_start: true
        # lk_pyramid flow: pyramid levels. Range [1, 10].
        levels: 4
      farneback:
        # farneback flow: pyramid scale. Range [0.1, 0.9].
        pyr_scale: 0.5
        # farneback flow: pyramid levels. Range [1, 10].
        levels: 4
        # farneback flow: averaging window, px. Range [3, 101].
        winsize: 15
        # farneback flow: iterations per level. Range [1, 50].
        iterations: 3
        # farneback flow: polynomial neighbourhood (odd). Range [5, 7].
        poly_n: 5
        # farneback flow: polynomial Gaussian sigma. Range [0.5, 3].
        poly_sigma: 1.1
        # farneback flow: start from the previous frame's flow.
        warm_start: false
      dis:
        # dis flow: OpenCV DIS preset. One of: ultrafast, fast, medium.
        preset: medium
        # dis flow: start from the previous frame's flow.
        warm_start: false
    flow_viz:
      # Flow magnitude (px/frame) drawn at full brightness in flow_viz. Range [0.001, 10000].
      # Read-only.
      max_px: 4.0

/**/blob_node:
  ros__parameters:
    # image_raw frames kept to pair each flow with its frame by stamp (motion evidence). Range [1,
    # 1000]. Read-only.
    image_buffer: 30
    segmentation:
      # Motion mask from flow: evidence (the default: camera-motion compensation, per-pixel noise,
      # background-model shapes confirmed by flow; it holds on real footage, see docs/motion.md)
      # or seed (the dissertation: |V|^2 against its running mean, then the filters). One of:
      # evidence, seed.
      mode: evidence
      evidence:
        # Evidence: subtract the dominant camera motion (a similarity fitted by RANSAC to tracked
        # corners) from the flow before thresholding.
        compensate: true
        # Evidence: a pixel moves where its squared residual flow is at least this multiple of its
        # own running median (swaying trees, flicker); 0: off. Range [0, 1000].
        noise_k: 6.0
        # Evidence: time constant of the per-pixel running median, in frames. Range [1, 100000].
        noise_frames: 50.0
        # Evidence: lowest squared residual flow counted as motion, in (px/frame)^2. Range [0,
        # 1e+06].
        floor: 0.04
        # Evidence: take the shape of moving regions from a MOG2 background model (exposure
        # compensated) where the flow confirms motion; false: flow alone, on textured pixels.
        background: true
        # Evidence: frames of history of the background model. Range [1, 100000].
        background_history: 500
        # Evidence: squared Mahalanobis distance from the background model above which a pixel is
        # foreground (MOG2 varThreshold). Range [1, 10000].
        background_var: 16.0
        # Evidence: a frame at least twice this wide, in pixels, is modelled by the background model
        # downscaled by the integer factor k = width // background_width (pixel-area mean, variance
        # bounds / k^2; docs/motion.md); 0: always at full size. Range [0, 100000].
        background_width: 0
        # Evidence: the background model learns the still scene, not the vehicles, where the last
        # frame held moving regions (slow vehicles and lanes of look-alike vehicles never become
        # background; off by default: on real footage it locks false regions in, docs/motion.md).
        selective: false
        # Evidence: the background model learns at most at 1 / (dwell_factor D), D the longest time
        # in frames a pixel stays covered by a moving region (its length along its motion over its
        # image speed), so a slow vehicle (a toy, a queue) never becomes background; 0, the
        # default: the model's own schedule. Range [0, 10000].
        dwell_factor: 0.0
        # Evidence without a background model: flow counts only where the image texture (smaller
        # structure-tensor eigenvalue) is at least this multiple of the image noise variance; 0:
        # everywhere. Range [0, 10000].
        confidence: 3.0
        # Evidence: within each moving region keep the pixels whose residual flow is at least this
        # share of the region peak (0: off). Range [0, 0.99].
        refine_fraction: 0.5
        # Evidence: a camera motion larger than this at the image corners, in px/frame, that most
        # tracked corners follow, resets the noise and background models (a PTZ move). Range [0.01,
        # 10000].
        reset_px: 4.0
      # Threshold on |V|^2 as a multiple of its running mean (the seed: 0.5). Range [0, 1000].
      factor: 0.5
      # Lowest threshold on |V|^2, in (px/frame)^2 (keeps a static scene, whose mean is noise, from
      # turning into motion). Range [0, 1e+06].
      floor: 0.25
      # Hysteresis: a moving region extends over the connected pixels whose |V|^2 is at least
      # this share of the threshold (above the floor); 1: off. Range [0.01, 1].
      low_factor: 1.0
      # Weight of the newest frame in an exponential running mean of |V|^2 (0: the mean over all
      # frames so far, as the seed). Range [0, 1].
      running_weight: 0.0
      # Median filter side applied to the motion mask, pixels (odd; 1: off). Range [1, 31].
      median_size: 5
      # Closing structuring element side, pixels (0 or 1: off). Range [0, 51].
      close_size: 5
      # Opening structuring element side, pixels (0 or 1: off). Range [0, 51].
      open_size: 3
      # Half-maximum refinement: within each moving region keep the pixels whose |V| is at least
      # this share of the region peak |V| (0.5: the half maximum, where the smoothed flow
      # crosses the vehicle outline; 0: off). Range [0, 0.99].
      refine_fraction: 0.0
      # Percentile of |V| within a region taken as its peak for the refinement. Range [1, 100].
      refine_percentile: 90.0
      # Units of the motion threshold: road (with a calibration, the road speed |J V| / dt of
      # each pixel against road_floor and road_factor, and |V|^2 against road_pixel_floor) or
      # image (|V|^2 in (px/frame)^2, the seed). Without a calibration it is always image. One
      # of: image, road.
      space: image
      # Road-unit threshold: lowest road speed counted as motion, in m/s. Range [0, 1000].
      road_floor: 5.0
      # Road-unit threshold: a multiple of the running mean of the squared road speed of the
      # pixels above road_pixel_floor (0: road_floor alone). Range [0, 1000].
      road_factor: 0.0
      # Road-unit threshold: lowest |V|^2 counted as motion, in (px/frame)^2 (the flow noise
      # floor; floor is not used in road units). Range [0, 1e+06].
      road_pixel_floor: 0.5
      # Background noise: a pixel moves only where |V|^2 is at least this multiple of its
      # running median of |V|^2 (flow noise of textured or flickering background); 0: off.
      # Range [0, 1000].
      noise_factor: 0.0
      # Step per frame of the per-pixel running median of |V|^2, in (px/frame)^2. Range [1e-06,
      # 1000].
      noise_step: 0.02
    blobs:
      # Smallest blob kept, in pixels. Range [1, 10000000].
      min_area: 40
      # Largest blob kept, in pixels. Range [1, 100000000].
      max_area: 1000000
      # Region of interest polygon in pixels as u1, v1, u2, v2, ... (at least 3 points; empty: the
      # whole image). Blobs cut by it are tracked but not measured. Range [-100000, 100000].
      roi: []

/**/speed_node:
  ros__parameters:
    tracking:
      # Image point of a blob mapped to the road: centroid_at_height (the centroid on the plane z =
      # point_height_m, the default), bottom_centre (ground contact of the box) or centroid (the
      # seed, on z = 0). One of: bottom_centre, centroid, centroid_at_height.
      measure_point: centroid_at_height
      # Height above the road of a vehicle centroid, for centroid_at_height, in metres (a car: about
      # 0.7); 0, the default: point_height_footprints times each track's footprint (scale-free:
      # 1:20 toys, cars and trucks alike). Range [0, 10].
      point_height_m: 0.0
      # Height of the centroid for centroid_at_height, in footprints (a track's running footprint
      # size on the road, from its blobs: the side of a square of its road area), when
      # point_height_m is 0. Range [0, 10].
      point_height_footprints: 0.09
      # Consecutive associated frames before a track is born (gets an id). Range [1, 100].
      min_hits: 3
      # A track without a blob for longer than this dies, in seconds. Range [0, 60].
      max_coast_s: 0.5
      # Largest distance from the predicted position a blob may be associated at, in road units
      # (metres, or pixels without calibration); 0: gate_footprints times the track's footprint.
      # Range [0, 1e+06].
      gate: 0.0
      # Association gate in footprints (the track's running footprint size on the road), when gate
      # is 0: the same default holds for toy cars and trucks. Range [0.001, 1000].
      gate_footprints: 0.6
      # A blob whose box overlaps the predicted box of a track at least this much (intersection
      # over union) may be associated beyond the gate. Range [0, 1].
      min_iou: 0.3
      # Kalman process noise: white acceleration spectral density, in road units^2 per s^3; 0:
      # accel_noise_footprints times the square of the track's footprint. Range [0, 10000].
      accel_noise: 0.0
      # Kalman process noise in footprints^2 per s^3, when accel_noise is 0. Range [1e-06, 10000].
      accel_noise_footprints: 0.04
      # Kalman measurement noise (standard deviation) of a road position, in road units; 0:
      # meas_noise_footprints times the track's footprint. Range [0, 10000].
      meas_noise: 0.0
      # Kalman measurement noise in footprints, when meas_noise is 0. Range [1e-06, 10].
      meas_noise_footprints: 0.025
      # Weight of (1 - box overlap) in the assignment cost beside the normalised distance. Range
      # [0, 100].
      iou_weight: 1.0
      # Kalman process noise across the heading (a lane change): white acceleration spectral
      # density, in road units^2 per s^3; 0: the same as along it (isotropic). Range [0, 10000].
      lateral_accel_noise: 0.0
      # Mahalanobis association gate: a blob is associated only within this many standard
      # deviations of the Kalman innovation covariance (0: off). Range [0, 100].
      gate_sigma: 0.0
      # Kalman measurement noise of the image point, in pixels, mapped to the road through the
      # calibration (large along the view in the far field) and added to meas_noise; 0: off.
      # Range [0, 1000].
      meas_noise_px: 0.0
      # The live speed of a track is stable (vehicles field stable = 1) once its standard deviation
      # is under this share of the speed (or of one footprint per second for a slow vehicle); it
      # turns unstable again above 1.5 times that. Range [0.0001, 10].
      stable_sigma: 0.06
      # Smoother of the live speed: window (a line fit of the last second of measured positions,
      # outliers refitted out) or rts (fixed-lag Rauch-Tung-Striebel on the Kalman filter). One of:
      # window, rts.
      live_method: window
      # A lost vehicle waits this long, in seconds, for a new track that starts where it would
      # be by then, moving the same way, to continue it (same id, one report entry); it is
      # reported after that. 0: off. Range [0, 60].
      stitch_s: 2.0
      # A track gets its id (is reported) only once one of its blobs was whole, not cut by the
      # image border or the region of interest: a vehicle only ever seen partly is not measured.
      confirm_whole: true
      # A track gets its id only once it is this many footprints (its running footprint size)
      # from where it started (with confirm_whole: from where its blob was first whole, since a
      # cut blob moves as its cut does): ghosts, flicker and the edge of a parked car do not
      # travel. 0: off. Range [0, 100].
      confirm_travel: 0.5
      # A stamp this many seconds before the last one is a jump back (a bag restarted): every track
      # is ended and tracking restarts. Smaller backward steps and duplicates are dropped and
      # counted. Range [0, 1e+06].
      backward_reset_s: 1.0
    speed:
      # Per-vehicle speed: fit (robust Theil-Sen line of position against time), path (the seed:
      # distance / time) or auto (fit unless the track is not straight). One of: auto, fit, path.
      method: auto
      # Fewest well-measured frames a vehicle needs for a speed. Range [2, 10000].
      min_measured_frames: 5
      # Shortest well-measured time span a vehicle needs for a speed, in seconds. Range [0, 10000].
      min_duration_s: 0.2
    frame_index:
      # The topic whose messages number the frames (the frame indices of the report): image_raw,
      # subscribed all the time, or camera_info (one per frame with the header of the image, as
      # intake_node publishes), with image_raw then subscribed only while overlay is (and from
      # the match of a camera_info publisher to its first message); vspeed.launch.py:
      # camera_info. One of: image_raw, camera_info.
      # Read-only.
      topic: image_raw
    overlay:
      # image_raw frames kept to match the overlay to blobs by stamp. Range [1, 1000]. Read-only.
      buffer: 30
    markers:
      # Longest trajectory strip per vehicle in markers. Range [2, 100000]. Read-only.
      trajectory_points: 200
    # frame_id of vehicles and markers (the road frame); empty: the image's. Read-only.
    road_frame_id: ''
