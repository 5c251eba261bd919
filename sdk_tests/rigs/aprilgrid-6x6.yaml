target_type: 'aprilgrid'
tagCols: 6
tagRows: 6
tagSize: 0.06  # edge of one tag [m]
tagSpacing: 0.3  # gap between tags / tagSize
