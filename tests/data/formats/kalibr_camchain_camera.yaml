# A camchain.yaml as written by kalibr_calibrate_cameras (no IMU, one pinhole-equidistant
# camera): github.com/ethz-asl/kalibr, file working_directory/camchain-camera.yaml
# (commit fbc8136655348d64b46e4dac1255d1e178ddde1c). Values unchanged from there.
cam0:
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: [-0.005908650672531068, 0.01587953759563821, -0.024196671184075886,
    0.015501252412920248]
  distortion_model: equidistant
  intrinsics: [277.95596230891084, 278.4167467580337, 315.5269754313737, 244.46893770533453]
  resolution: [640, 480]
  rostopic: /cam0/image_raw
