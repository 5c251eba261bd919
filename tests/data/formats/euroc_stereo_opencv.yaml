%YAML:1.0
---
# EuRoC MAV stereo pair in the OpenCV stereo_calib sample style (M1/M2 names, image_size):
# intrinsics from the EuRoC dataset sensor.yaml files, R and T = T_cn_cnm1 (cam0 -> cam1) of
# msckf_vio's config/camchain-imucam-euroc.yaml (see euroc_camchain-imucam_msckf_vio.yaml).
image_size: [ 752, 480 ]
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 458.654, 0., 367.215, 0., 457.296, 248.375, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05 ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 457.587, 0., 379.999, 0., 456.134, 255.238, 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ -0.28368365, 0.07451284, -0.00010473, -3.55590700e-05 ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0.999997256477881, 0.002312067192424, 0.000376008102415,
       -0.002317135723281, 0.999898048506644, 0.014089835846648,
       -0.000343393120525, -0.014090668452714, 0.999900662637729 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.110073808127187, 0.000399121547014, -0.000853702503357 ]
