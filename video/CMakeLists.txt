# tele_video: RGB frame buffers, a frame pool and the TurboJPEG codec for the slave's camera
# stream. Depends on tele::core and TurboJPEG (Debian: libturbojpeg0-dev), never on drivers.
find_path(TELE_TURBOJPEG_INCLUDE_DIR turbojpeg.h REQUIRED)
find_library(TELE_TURBOJPEG_LIBRARY NAMES turbojpeg REQUIRED)

add_library(tele_video STATIC
  src/frame.cpp
  src/frame_pool.cpp
  src/jpeg.cpp)
add_library(tele::video ALIAS tele_video)
target_include_directories(tele_video PUBLIC include)
# turbojpeg.h stays out of the public headers: consumers need neither its path nor its macros.
target_include_directories(tele_video SYSTEM PRIVATE ${TELE_TURBOJPEG_INCLUDE_DIR})
target_link_libraries(tele_video PUBLIC tele::core PRIVATE ${TELE_TURBOJPEG_LIBRARY} tele_options)
