<?xml version="1.0"?>
<opencv_storage>
<!-- DAVIS346 with a 5.9 mm lens (fx = fy = 320 px at 18.5 um pitch), DV legacy calibration format -->
<DAVIS346_00000499>
  <camera_matrix type_id="opencv-matrix">
    <rows>3</rows>
    <cols>3</cols>
    <dt>d</dt>
    <data>320. 0. 173. 0. 320. 130. 0. 0. 1.</data></camera_matrix>
  <distortion_coefficients type_id="opencv-matrix">
    <rows>1</rows>
    <cols>5</cols>
    <dt>d</dt>
    <data>0. 0. 0. 0. 0.</data></distortion_coefficients>
  <image_width>346</image_width>
  <image_height>260</image_height>
</DAVIS346_00000499>
<type>camera</type>
<use_fisheye_model>0</use_fisheye_model>
</opencv_storage>
