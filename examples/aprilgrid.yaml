target_type: 'aprilgrid'
tagCols: 6           # number of apriltags
tagRows: 6           # number of apriltags
tagSize: 0.037654321 # size of apriltag, edge to edge [m]
tagSpacing: 0.3      # ratio of space between tags to tagSize
