# The operator's window: GLFW + OpenGL 3.3 core + Dear ImGui, from Debian's packages.
find_package(glfw3 3.3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET GLOBAL stb)  # GLOBAL: tests read PNGs with it

# The 3D view of the arm and the work cell (OpenGL 3.3 core through libepoxy).
add_library(tele_gui_scene STATIC
  src/scene_renderer.cpp)
add_library(tele::gui_scene ALIAS tele_gui_scene)
target_include_directories(tele_gui_scene PUBLIC include)
target_link_libraries(tele_gui_scene PUBLIC tele::arm tele::drivers tele::core PkgConfig::EPOXY
                      PRIVATE tele_options)

# The window itself: panels, input, the camera texture, screenshots.
add_library(tele_gui STATIC
  src/operator_window.cpp)
add_library(tele::gui ALIAS tele_gui)
target_include_directories(tele_gui PUBLIC include)
target_link_libraries(tele_gui PUBLIC tele::engine tele::gui_scene
                      PRIVATE glfw PkgConfig::IMGUI PkgConfig::STB PkgConfig::EPOXY tele_options)
