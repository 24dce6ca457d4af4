# tele_video: RGB frame buffers, a frame pool and the TurboJPEG codec for the slave's camera
# stream, and the time-sliced decoder for the master's, on libjpeg's API. Depends on tele::core,
# TurboJPEG (Debian: libturbojpeg0-dev) and libjpeg-turbo's libjpeg (libjpeg62-turbo-dev), never
# on drivers.
find_path(TELE_TURBOJPEG_INCLUDE_DIR turbojpeg.h REQUIRED)
find_library(TELE_TURBOJPEG_LIBRARY NAMES turbojpeg REQUIRED)
find_path(TELE_JPEG_INCLUDE_DIR jpeglib.h REQUIRED)
find_library(TELE_JPEG_LIBRARY NAMES jpeg REQUIRED)

add_library(tele_video STATIC
  src/frame.cpp
  src/frame_pool.cpp
  src/frame_exchange.cpp
  src/jpeg.cpp
  src/sliced_jpeg_decoder.cpp)
add_library(tele::video ALIAS tele_video)
target_include_directories(tele_video PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# turbojpeg.h and jpeglib.h stay out of the public headers: consumers need neither their paths nor
# their macros.
target_include_directories(tele_video SYSTEM PRIVATE ${TELE_TURBOJPEG_INCLUDE_DIR}
                                                     ${TELE_JPEG_INCLUDE_DIR})
target_link_libraries(tele_video PUBLIC tele::core
                                 PRIVATE ${TELE_TURBOJPEG_LIBRARY} ${TELE_JPEG_LIBRARY} $<BUILD_INTERFACE:tele_options>)
