# Kalibr's AprilGrid target description: github.com/ethz-asl/kalibr, file
# working_directory/april_6x6_80x80cm.yaml (commit bb1fb545b3c5276541c95214d5aa7d1875f02a79).
target_type: 'aprilgrid' #gridtype
tagCols: 6               #number of apriltags
tagRows: 6               #number of apriltags
tagSize: 0.088           #size of apriltag, edge to edge [m]
tagSpacing: 0.3          #ratio of space between tags to tagSize
                         #example: tagSize=2m, spacing=0.5m --> tagSpacing=0.25[-]
