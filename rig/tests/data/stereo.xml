<?xml version="1.0"?>
<opencv_storage>
<imageSize>
  1280 720</imageSize>
<cameraMatrix1 type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    914. 0. 640. 0. 914. 360. 0. 0. 1.</data></cameraMatrix1>
<distCoeffs1 type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.050000000000000003 0.012 0.00040000000000000002
    -0.00020000000000000001 -0.0030000000000000001</data></distCoeffs1>
<cameraMatrix2 type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    916.5 0. 637.25 0. 915.75 362.5 0. 0. 1.</data></cameraMatrix2>
<distCoeffs2 type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.048000000000000001 0.010999999999999999 -0.00029999999999999997
    0.0001 0.</data></distCoeffs2>
<R type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    0.99939082701909576 0. 0.034899496702500969 0. 1. 0.
    -0.034899496702500969 0. 0.99939082701909576</data></R>
<T type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    -0.12 0.00050000000000000001 0.001</data></T>
<E type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1. 0. 0. 0. 1. 0. 0. 0. 1.</data></E>
<F type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1. 0. 0. 0. 1. 0. 0. 0. 1.</data></F>
<rms>0.23000000000000001</rms>
</opencv_storage>
