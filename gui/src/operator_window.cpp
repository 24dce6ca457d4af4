#include "tele/gui/operator_window.hpp"

// libepoxy's GL header first, then GLFW without its own GL header.
#include <epoxy/gl.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>
#include <stb_image_write.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <thread>

#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/fixed_ring.hpp"
#include "tele/core/histogram.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/gui/scene_renderer.hpp"

namespace tele::gui {

namespace {

constexpr double kRadToDeg = 57.29577951308232;
constexpr size_t kPlotPoints = 300;  // 10 s at 30 points/s
constexpr int64_t kPlotPeriodNs = 33'333'333;
constexpr double kHandMetresPerPixel = 0.0005;  // a drag moves the hand 0.5 mm per pixel
constexpr double kHandMetresPerNotch = 0.005;   // a wheel notch moves it 5 mm in depth
constexpr double kGhostShowM = 0.003;    // the real arm's ghost shows 3 mm away from the VR arm
constexpr double kContactShowM = 0.004;  // the contact marker shows within 4 mm of a surface

// The last kPlotPoints values of `r` (zeros before them), under "TITLE: now NEWEST".
void plotRing(const char* id, const char* title, const FixedRing<float>& r, ImVec2 size) {
  char label[96];
  std::snprintf(label, sizeof label, "%s: now %.2f", title, r.empty() ? 0.0f : r.back());
  ImGui::TextUnformatted(label);
  const float peak = *std::max_element(r.data(), r.data() + r.capacity());
  ImGui::PlotLines(id, r.data(), static_cast<int>(r.capacity()), static_cast<int>(r.writeIndex()),
                   nullptr, 0.0f, std::max(1.0f, peak * 1.2f), size);
}

void glfwErrorToStderr(int code, const char* what) {
  std::fprintf(stderr, "glfw error %d: %s\n", code, what);
}

ImVec4 stateColour(bool good) {
  return good ? ImVec4(0.35f, 0.85f, 0.4f, 1.0f) : ImVec4(0.95f, 0.3f, 0.25f, 1.0f);
}

}  // namespace

WindowLayout computeLayout(int width, int height, int video_w, int video_h) noexcept {
  WindowLayout l;
  const int top_h = std::max(1, height * 2 / 3);
  const int video_area_w = std::min(width * 2 / 3, top_h * 16 / 9);
  l.video_area = Rect{0, 0, video_area_w, top_h};
  l.scene = Rect{video_area_w, 0, width - video_area_w, top_h};
  const int bottom_h = height - top_h;
  l.joints = Rect{0, top_h, width / 4, bottom_h};
  l.camera = Rect{width / 4, top_h, width / 4, bottom_h};
  l.status = Rect{width / 2, top_h, width - width / 2, bottom_h};
  if (video_w > 0 && video_h > 0) {
    // Never enlarged: 1:1 when it fits, so that every pixel on screen is a decoded one.
    const double s = std::min({1.0, static_cast<double>(l.video_area.w) / video_w,
                               static_cast<double>(l.video_area.h) / video_h});
    const int w = static_cast<int>(std::floor(video_w * s));
    const int h = static_cast<int>(std::floor(video_h * s));
    l.video = Rect{(l.video_area.w - w) / 2, (l.video_area.h - h) / 2, w, h};
  }
  return l;
}

void writeImage(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb) {
  if (width <= 0 || height <= 0 || rgb.size() != static_cast<size_t>(width) * height * 3) {
    throw Error("screenshot: no pixels to write to " + path);
  }
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  const bool jpeg = ext == ".jpg" || ext == ".jpeg";
  const int ok = jpeg ? stbi_write_jpg(path.c_str(), width, height, 3, rgb.data(), 90)
                      : stbi_write_png(path.c_str(), width, height, 3, rgb.data(), width * 3);
  if (ok == 0) throw Error("screenshot: cannot write " + path);
}

struct OperatorWindow::Impl {
  Impl(MasterEngine& e, const Profile& p, PointerStylus* s, const WindowOptions& o)
      : engine(e),
        profile(p),
        stylus(s),
        options(o),
        kin(ArmGeometry{}),
        cell(WorkCell::standard()),
        device_in_base(deviceInBase(p)),
        q_shown(ArmGeometry{}.q_home) {}

  MasterEngine& engine;
  Profile profile;
  PointerStylus* stylus;
  WindowOptions options;
  GLFWwindow* window = nullptr;
  std::string renderer;  // GL_RENDERER, for the metrics
  bool imgui_glfw = false;
  bool imgui_gl = false;
  std::unique_ptr<SceneRenderer> scene;
  OrbitCamera view;
  ArmKinematics kin;
  WorkCell cell;
  Quat device_in_base;

  // Video texture, attached to a framebuffer to blit it from.
  GLuint texture = 0;
  GLuint video_fbo = 0;
  std::vector<uint32_t> rgba;  // the frame as RGBA (little endian: R in the low byte)
  int tex_w = 0;
  int tex_h = 0;

  // What the panels show.
  MasterStatus status;
  bool have_status = false;
  JointVector q_shown;
  bool have_real = false;
  JointVector q_real = JointVector::Zero();
  FixedRing<float> plot_delay{kPlotPoints};
  FixedRing<float> plot_force{kPlotPoints};
  float delay_max = 0.0f;
  float force_max = 0.0f;
  int64_t last_plot_ns = 0;
  bool gripper = false;

  // Pacing and metrics.
  int64_t next_frame_ns = 0;
  int64_t last_swap_ns = 0;
  uint64_t frames = 0;
  uint64_t video_frames_shown = 0;
  uint64_t camera_clicks = 0;
  uint64_t estop_engage_requests = 0;
  uint64_t estop_clear_requests = 0;
  std::map<std::string, Rect> button_rects;  // where each camera button was drawn last
  Histogram frame_interval_ns;
  Histogram draw_ns;
  Histogram video_to_screen_ns;
  int64_t pending_capture_ns = 0;  // capture time (slave clock) of a frame taken, not yet shown
  std::string screenshot_path;

  void open();
  void close() noexcept;
  // Window size in screen coordinates and in framebuffer pixels, this frame.
  int win_w = 0;
  int win_h = 0;
  int fb_w = 0;
  int fb_h = 0;
  // `r` (window coordinates, origin top left) in framebuffer pixels, origin bottom left.
  [[nodiscard]] Rect toGl(const Rect& r) const noexcept;
  void handleInput(const WindowLayout& l);
  void pace();
  void uploadFrame(const video::RgbFrame& f);
  void clear(const Rect& r, float grey);
  void drawVideo(const WindowLayout& l);
  void drawPanels(const WindowLayout& l);
  void cameraButton(const char* label, net::CameraControlMsg c, const ImVec2& size);
  // Keeps where the last item (a button) was drawn under `label`, for synthetic input.
  void recordRect(const char* label);
  // The E-STOP and Clear buttons, E and shift+E, and the e-stop's state as the slave reports it.
  void estopControls();
};

void OperatorWindow::Impl::open() {
  glfwSetErrorCallback(glfwErrorToStderr);
  if (!glfwInit()) {
    throw Error(
        "window: cannot open the display (is DISPLAY set? headless machines: run under "
        "xvfb-run, or use --headless)");
  }
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  window = glfwCreateWindow(options.width, options.height, options.title.c_str(), nullptr, nullptr);
  if (!window) {
    glfwTerminate();
    throw Error("window: no OpenGL 3.3 core context on this display");
  }
  glfwMakeContextCurrent(window);
  glfwSwapInterval(0);  // paced by frame() itself: Xvfb has no vertical blank
  renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));

  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // the layout is fixed: nothing to remember
  ImGui::StyleColorsDark();
  // The panels' background is a scissored clear (cheap), not a blended quad per panel (a
  // software renderer pays for every blended pixel): Dear ImGui skips fully transparent fills.
  ImGui::GetStyle().Colors[ImGuiCol_WindowBg].w = 0.0f;
  ImGui::GetStyle().AntiAliasedLines = false;  // the plots' lines: half the triangles
  imgui_glfw = ImGui_ImplGlfw_InitForOpenGL(window, true);
  imgui_gl = imgui_glfw && ImGui_ImplOpenGL3_Init("#version 330 core");
  if (!imgui_gl) throw Error("window: Dear ImGui's GLFW/OpenGL 3 back ends did not start");

  scene = std::make_unique<SceneRenderer>(ArmGeometry{}, cell);
  glGenTextures(1, &texture);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);  // no mipmaps
  glGenFramebuffers(1, &video_fbo);
}

void OperatorWindow::Impl::close() noexcept {
  if (!window) return;
  glfwMakeContextCurrent(window);
  if (video_fbo) glDeleteFramebuffers(1, &video_fbo);
  if (texture) glDeleteTextures(1, &texture);
  scene.reset();
  if (imgui_gl) ImGui_ImplOpenGL3_Shutdown();
  if (imgui_glfw) ImGui_ImplGlfw_Shutdown();
  if (ImGui::GetCurrentContext()) ImGui::DestroyContext();
  glfwDestroyWindow(window);
  glfwTerminate();
  window = nullptr;
}

// Mouse and keyboard: the 3D view's drags move the hand (pointer stylus) or orbit the view.
void OperatorWindow::Impl::handleInput(const WindowLayout& l) {
  const ImGuiIO& io = ImGui::GetIO();
  const bool in_scene = l.scene.contains(io.MousePos.x, io.MousePos.y) && !io.WantCaptureMouse;
  const ImVec2 d = io.MouseDelta;
  if (in_scene && ImGui::IsMouseDown(ImGuiMouseButton_Right)) {
    view.yaw_rad -= d.x * 0.005;
    view.pitch_rad = std::clamp(view.pitch_rad + d.y * 0.005, -0.2, 1.5);
  }
  if (in_scene && io.MouseWheel != 0.0f && io.KeyCtrl) {
    view.distance_m = std::clamp(view.distance_m * std::pow(0.9, io.MouseWheel), 0.4, 5.0);
  }
  if (!stylus) return;
  // The hand moves in the base frame along the view's axes; the stylus moves by that divided by
  // the teleoperation scale, in the device frame.
  const Vec3 forward = view.up().cross(view.right());
  Vec3 d_base = Vec3::Zero();
  if (in_scene && ImGui::IsMouseDown(ImGuiMouseButton_Left)) {
    if (io.KeyShift) {
      d_base = forward * (-d.y * kHandMetresPerPixel);
    } else {
      d_base = (view.right() * d.x - view.up() * d.y) * kHandMetresPerPixel;
    }
  }
  if (in_scene && io.MouseWheel != 0.0f && !io.KeyCtrl) {
    d_base += forward * (io.MouseWheel * kHandMetresPerNotch);
  }
  if (d_base.squaredNorm() > 0.0) {
    stylus->moveBy(device_in_base.conjugate() * d_base / profile.master.position_scale);
  }
  // Dear ImGui 1.86 indexes keys by the GLFW back end's key codes.
  if (!io.WantCaptureKeyboard && ImGui::IsKeyPressed(GLFW_KEY_G, false)) gripper = !gripper;
  const bool clutch = !io.WantCaptureKeyboard && ImGui::IsKeyDown(GLFW_KEY_SPACE);
  const uint32_t buttons = (clutch ? kButtonClutch : 0u) | (gripper ? kButtonGripper : 0u);
  if (buttons != stylus->state().buttons) stylus->setButtons(buttons);
}

// RGB to RGBA here, in one tight loop: handed RGB, a software renderer converts byte by byte (a
// quarter of the window thread's time at 1280x720, 30 frames/s); handed RGBA, it copies.
void OperatorWindow::Impl::uploadFrame(const video::RgbFrame& f) {
  const size_t n = static_cast<size_t>(f.width()) * f.height();
  if (rgba.size() < n) rgba.resize(n);
  for (int y = 0; y < f.height(); ++y) {
    const uint8_t* s = f.row(y);
    uint32_t* d = rgba.data() + static_cast<size_t>(y) * f.width();
    // Four bytes at a time (the fourth is the next pixel's red, replaced by the opaque alpha);
    // the row's last pixel byte by byte, so as not to read past the frame.
    const int w = f.width();
    for (int x = 0; x + 1 < w; ++x, s += 3) {
      uint32_t v;
      std::memcpy(&v, s, 4);
      d[x] = v | 0xFF000000u;
    }
    d[w - 1] = uint32_t{s[0]} | uint32_t{s[1]} << 8 | uint32_t{s[2]} << 16 | 0xFF000000u;
  }
  glBindTexture(GL_TEXTURE_2D, texture);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
  if (f.width() != tex_w || f.height() != tex_h) {
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, f.width(), f.height(), 0, GL_RGBA, GL_UNSIGNED_BYTE,
                 rgba.data());
    tex_w = f.width();
    tex_h = f.height();
    glBindFramebuffer(GL_FRAMEBUFFER, video_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, texture, 0);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
  } else {
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, f.width(), f.height(), GL_RGBA, GL_UNSIGNED_BYTE,
                    rgba.data());
  }
}

Rect OperatorWindow::Impl::toGl(const Rect& r) const noexcept {
  const double sx = win_w > 0 ? static_cast<double>(fb_w) / win_w : 1.0;
  const double sy = win_h > 0 ? static_cast<double>(fb_h) / win_h : 1.0;
  const int x0 = static_cast<int>(std::lround(r.x * sx));
  const int x1 = static_cast<int>(std::lround((r.x + r.w) * sx));
  const int y0 = fb_h - static_cast<int>(std::lround((r.y + r.h) * sy));
  const int y1 = fb_h - static_cast<int>(std::lround(r.y * sy));
  return Rect{x0, y0, x1 - x0, y1 - y0};
}

void OperatorWindow::Impl::clear(const Rect& r, float grey) {
  const Rect g = toGl(r);
  glEnable(GL_SCISSOR_TEST);
  glScissor(g.x, g.y, g.w, g.h);
  glClearColor(grey, grey, grey, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT);
  glDisable(GL_SCISSOR_TEST);
}

// The camera frame goes to the window by a blit (a copy, flipped: its first row is the top), not
// a blended quad; the rest of the video area is cleared.
void OperatorWindow::Impl::drawVideo(const WindowLayout& l) {
  const bool covered = tex_w > 0 && l.video.x == l.video_area.x && l.video.y == l.video_area.y &&
                       l.video.w == l.video_area.w && l.video.h == l.video_area.h;
  if (!covered) clear(l.video_area, 0.07f);
  if (tex_w == 0) return;
  const Rect g = toGl(l.video);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, video_fbo);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  const bool one_to_one = g.w == tex_w && g.h == tex_h;
  glBlitFramebuffer(0, 0, tex_w, tex_h, g.x, g.y + g.h, g.x + g.w, g.y, GL_COLOR_BUFFER_BIT,
                    one_to_one ? GL_NEAREST : GL_LINEAR);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
}

void OperatorWindow::Impl::cameraButton(const char* label, net::CameraControlMsg c,
                                        const ImVec2& size) {
  if (ImGui::Button(label, size)) {
    ++camera_clicks;
    (void)engine.sendCameraControl(c);
  }
  recordRect(label);
}

void OperatorWindow::Impl::recordRect(const char* label) {
  const ImVec2 lo = ImGui::GetItemRectMin();
  const ImVec2 hi = ImGui::GetItemRectMax();
  button_rects[label] = Rect{static_cast<int>(lo.x), static_cast<int>(lo.y),
                             static_cast<int>(hi.x - lo.x), static_cast<int>(hi.y - lo.y)};
}

void OperatorWindow::Impl::estopControls() {
  // A red E-STOP button where the eye lands first, and the clear beside it.
  ImGui::PushStyleColor(ImGuiCol_Button, ImVec4(0.75f, 0.05f, 0.05f, 1.0f));
  ImGui::PushStyleColor(ImGuiCol_ButtonHovered, ImVec4(0.9f, 0.1f, 0.1f, 1.0f));
  ImGui::PushStyleColor(ImGuiCol_ButtonActive, ImVec4(1.0f, 0.25f, 0.2f, 1.0f));
  bool engage = ImGui::Button("E-STOP", ImVec2(150.0f, 36.0f));
  ImGui::PopStyleColor(3);
  recordRect("E-STOP");
  ImGui::SameLine();
  bool clear = ImGui::Button("Clear e-stop", ImVec2(130.0f, 36.0f));
  recordRect("Clear e-stop");
  // The keys: E engages, shift+E clears (Dear ImGui 1.86: GLFW key codes).
  const ImGuiIO& io = ImGui::GetIO();
  if (!io.WantCaptureKeyboard && ImGui::IsKeyPressed(GLFW_KEY_E, false)) {
    (io.KeyShift ? clear : engage) = true;
  }
  if (engage) {
    ++estop_engage_requests;
    (void)engine.requestEStop(true);
  } else if (clear) {
    ++estop_clear_requests;
    (void)engine.requestEStop(false);
  }
  // The slave's word once it has spoken; until then what was asked (here, or on tele-master's
  // terminal: the engine's standing request).
  ImGui::SameLine();
  const bool estop_wanted = engage || (!clear && have_status && status.estop_requested);
  const bool engaged = have_status && status.safety_valid && status.estop_engaged;
  if (engaged) {
    ImGui::TextColored(stateColour(false),
                       estop_wanted ? "E-STOP ENGAGED" : "E-STOP ENGAGED (clearing)");
  } else if (estop_wanted) {
    ImGui::TextColored(ImVec4(0.95f, 0.7f, 0.2f, 1.0f), "E-STOP requested");
  } else {
    ImGui::TextColored(stateColour(true), "e-stop clear");
  }
  if (have_status && status.safety_valid && status.slave_last_stop != "none") {
    ImGui::SameLine();
    ImGui::Text("| last stop: %s (%llu)", status.slave_last_stop.c_str(),
                static_cast<unsigned long long>(status.slave_safety_stops));
  }
}

void OperatorWindow::Impl::drawPanels(const WindowLayout& l) {
  constexpr ImGuiWindowFlags kPanel = ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize |
                                      ImGuiWindowFlags_NoCollapse |
                                      ImGuiWindowFlags_NoSavedSettings;
  auto place = [](const Rect& r) {
    ImGui::SetNextWindowPos(ImVec2(static_cast<float>(r.x), static_cast<float>(r.y)));
    ImGui::SetNextWindowSize(ImVec2(static_cast<float>(r.w), static_cast<float>(r.h)));
  };

  if (tex_w == 0) {
    ImGui::GetBackgroundDrawList()->AddText(
        ImVec2(static_cast<float>(l.video_area.x + 20), static_cast<float>(l.video_area.y + 20)),
        IM_COL32(200, 200, 200, 255),
        profile.video.enabled ? "waiting for the camera..." : "video off (video.enabled = false)");
  }

  place(l.joints);
  ImGui::Begin("Joint angles", nullptr, kPanel);
  if (ImGui::BeginTable("joints", 3, ImGuiTableFlags_Borders | ImGuiTableFlags_RowBg)) {
    ImGui::TableSetupColumn("joint");
    ImGui::TableSetupColumn("VR arm (deg)");
    ImGui::TableSetupColumn("real arm (deg)");
    ImGui::TableHeadersRow();
    for (int j = 0; j < kArmJoints; ++j) {
      ImGui::TableNextRow();
      ImGui::TableNextColumn();
      ImGui::Text("J%d", j + 1);
      ImGui::TableNextColumn();
      ImGui::Text("%8.2f", q_shown[j] * kRadToDeg);
      ImGui::TableNextColumn();
      if (have_real) {
        ImGui::Text("%8.2f", q_real[j] * kRadToDeg);
      } else {
        ImGui::TextUnformatted("-");
      }
    }
    ImGui::EndTable();
  }
  if (stylus) {
    const Vec3 p = stylus->state().X_device_stylus.p * 1e3;
    ImGui::Text("stylus %.1f %.1f %.1f mm%s%s", p.x(), p.y(), p.z(),
                stylus->state().buttons & kButtonClutch ? "  CLUTCH" : "",
                gripper ? "  GRIPPER" : "");
  } else {
    ImGui::TextUnformatted("hand: scripted operator");
  }
  ImGui::End();

  place(l.camera);
  ImGui::Begin("Camera", nullptr, kPanel);
  const float bw = (static_cast<float>(l.camera.w) - 40.0f) / 3.0f;
  const ImVec2 b(bw, 36.0f);
  // Three rows of three: zoom at the top corners, pan left and right, tilt up and down around
  // home (a null label leaves a gap).
  struct Step {
    const char* label;
    net::CameraOp op;
    int16_t zoom, pan, tilt;
  };
  static constexpr Step kGrid[9] = {
      {"Zoom in", net::CameraOp::kZoomSteps, 1, 0, 0},
      {"Tilt up", net::CameraOp::kPanTiltSteps, 0, 0, 1},
      {"Zoom out", net::CameraOp::kZoomSteps, -1, 0, 0},
      {"Pan left", net::CameraOp::kPanTiltSteps, 0, 1, 0},
      {"Home", net::CameraOp::kSetPanTilt, 0, 0, 0},
      {"Pan right", net::CameraOp::kPanTiltSteps, 0, -1, 0},
      {nullptr, net::CameraOp::kPanTiltSteps, 0, 0, 0},
      {"Tilt down", net::CameraOp::kPanTiltSteps, 0, 0, -1},
      {nullptr, net::CameraOp::kPanTiltSteps, 0, 0, 0},
  };
  for (int i = 0; i < 9; ++i) {
    if (i % 3 != 0) ImGui::SameLine();
    const Step& g = kGrid[i];
    if (!g.label) {
      ImGui::Dummy(b);
      continue;
    }
    net::CameraControlMsg c;
    c.op = g.op;
    c.zoom_steps = g.zoom;
    c.pan_steps = g.pan;
    c.tilt_steps = g.tilt;
    cameraButton(g.label, c, b);
  }
  const bool following = have_status && status.camera_valid && status.camera.follow_hand;
  net::CameraControlMsg c;
  c.op = net::CameraOp::kFollowHand;
  c.on = !following;
  cameraButton(following ? "Follow hand: on" : "Follow hand: off", c, ImVec2(3 * bw + 16, 36.0f));
  if (have_status && status.camera_valid) {
    ImGui::Text("pan %.1f  tilt %.1f  fov %.1f deg  (control #%u applied)",
                status.camera.pan_rad * kRadToDeg, status.camera.tilt_rad * kRadToDeg,
                status.camera.hfov_rad * kRadToDeg, status.camera.last_control_id);
  } else {
    ImGui::TextUnformatted("camera: no state yet");
  }
  ImGui::End();

  place(l.status);
  ImGui::Begin("Status", nullptr, kPanel);
  estopControls();
  if (have_status) {
    const VrSyncStatus& s = status.sync;
    ImGui::Text("sync %s", enumName(s.mode));
    ImGui::SameLine();
    if (s.mode == SyncMode::kBlocking) {
      ImGui::TextColored(stateColour(!s.busy), s.busy ? "BUSY" : "READY");
      ImGui::SameLine();
    }
    ImGui::Text("| refused %llu | discrepancy p95 %.1f mm",
                static_cast<unsigned long long>(status.commands_refused), s.discrepancy_mm_p95);
    ImGui::Text("control %s", enumName(status.architecture));
    if (status.architecture == ControlArchitecture::kLocalModel) {
      ImGui::SameLine();
      if (status.model_fallback) {
        ImGui::TextColored(stateColour(false), "estimate refused: measured force");
      } else {
        ImGui::Text("| surface %.0f N/m at z %.1f mm, confidence %.2f",
                    status.model_stiffness_N_per_m, status.model_point.z() * 1e3,
                    status.model_confidence);
      }
    }
    ImGui::Text("threading %s", enumName(status.threading));
    if (status.threading == ThreadingMode::kSingle) {
      ImGui::SameLine();
      ImGui::Text("(time slice %d us)", profile.threading.time_slice_us);
    }
    ImGui::Text("link");
    ImGui::SameLine();
    ImGui::TextColored(stateColour(status.link_state == LinkState::kUp), "%s",
                       enumName(status.link_state));
    ImGui::SameLine();
    ImGui::Text("| RTT %.2f ms | clock offset %.3f ms | FT lost %llu | FT age %.1f ms",
                status.rtt_ms, status.clock_offset_ms,
                static_cast<unsigned long long>(status.ft_lost), status.ft_age_ms);
  } else {
    ImGui::TextUnformatted("waiting for the engine's status...");
  }
  const float pw = static_cast<float>(l.status.w) - 24.0f;
  const float ph = std::max(40.0f, (static_cast<float>(l.status.h) - 195.0f) / 2.0f);
  plotRing("##delay", "FT delay (ms), last 10 s", plot_delay, ImVec2(pw, ph));
  plotRing("##force", "force on the hand (N), last 10 s", plot_force, ImVec2(pw, ph));
  ImGui::End();
}

OperatorWindow::OperatorWindow(MasterEngine& engine, const Profile& profile, PointerStylus* stylus,
                               const WindowOptions& options)
    : impl_(std::make_unique<Impl>(engine, profile, stylus, options)) {
  if (profile.video.enabled && !engine.display().video()) {
    throw Error("window: call MasterEngine::enableDisplay() before start() to show the video");
  }
  try {
    impl_->open();
  } catch (...) {
    impl_->close();
    throw;
  }
  layout_ = computeLayout(options.width, options.height, profile.video.width, profile.video.height);
}

OperatorWindow::~OperatorWindow() {
  impl_->close();
}

void OperatorWindow::setStatus(const MasterStatus& status) {
  impl_->status = status;
  impl_->have_status = true;
}

void OperatorWindow::requestScreenshot(const std::string& path) {
  impl_->screenshot_path = path;
  screenshot_written_ = false;
  screenshot_error_.clear();
}

void OperatorWindow::screenPosition(int& x, int& y) const {
  glfwGetWindowPos(impl_->window, &x, &y);
}

Rect OperatorWindow::buttonRect(const std::string& label) const {
  const auto it = impl_->button_rects.find(label);
  return it == impl_->button_rects.end() ? Rect{} : it->second;
}

JointVector OperatorWindow::shownJointsDeg() const noexcept {
  return impl_->q_shown * kRadToDeg;
}

bool OperatorWindow::frame() {
  Impl& m = *impl_;
  glfwPollEvents();
  if (glfwWindowShouldClose(m.window)) return false;
  const int64_t t0 = nowNs();
  DisplayFeed& feed = m.engine.display();

  // Newest camera frame (the render stage's exchange): uploaded once, shown until a newer one.
  if (video::FrameExchange* x = feed.video()) {
    if (const video::RgbFrame* f = x->take()) {
      m.uploadFrame(*f);
      shown_ = f;
      m.pending_capture_ns = f->captureNs();
      ++m.video_frames_shown;
    }
  }
  // The VR arm at the displayed hand pose (IK seeded with the last), the real arm as reported.
  Pose hand;
  if (feed.shown_hand.read(hand)) {
    JointVector q;
    if (m.kin.inverse(hand, m.q_shown, q)) m.q_shown = q;
  }
  net::ArmStateMsg real;
  m.have_real = feed.arm_state.read(real);
  if (m.have_real) m.q_real = real.q;
  HapticLive live;
  (void)feed.haptic.read(live);  // zeros until the haptic loop's first tick
  // A plot point every 1/30 s: the largest value the frames since the last point saw.
  if (live.ft_delay_valid)
    m.delay_max = std::max(m.delay_max, static_cast<float>(live.ft_delay_ms));
  m.force_max = std::max(m.force_max, static_cast<float>(live.force_device_N.norm()));
  if (t0 - m.last_plot_ns >= kPlotPeriodNs) {
    m.plot_delay.push(m.delay_max);
    m.plot_force.push(m.force_max);
    m.delay_max = 0.0f;
    m.force_max = 0.0f;
    m.last_plot_ns = t0;
  }

  glfwGetFramebufferSize(m.window, &m.fb_w, &m.fb_h);
  glfwGetWindowSize(m.window, &m.win_w, &m.win_h);
  if (m.fb_w <= 0 || m.fb_h <= 0) {  // minimised: nothing to draw, a screenshot waits
    m.pace();
    return true;
  }
  layout_ = computeLayout(m.win_w, m.win_h, m.tex_w > 0 ? m.tex_w : m.profile.video.width,
                          m.tex_h > 0 ? m.tex_h : m.profile.video.height);

  ImGui_ImplOpenGL3_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  ImGui::NewFrame();
  m.handleInput(layout_);
  m.drawPanels(layout_);
  ImGui::Render();

  // No whole-window clear: the video, the scene and the panels' strip cover the window; only the
  // video area's margins and the strip are cleared.
  glViewport(0, 0, m.fb_w, m.fb_h);
  m.drawVideo(layout_);
  m.clear(Rect{0, layout_.joints.y, m.win_w, m.win_h - layout_.joints.y}, 0.06f);
  SceneView sv;
  sv.arm_joints = m.kin.jointPositions(m.q_shown);
  // The real arm's ghost where it parts from the VR arm; where they coincide it would only
  // speckle the VR arm (the two surfaces fight for the same depth).
  if (m.have_real) {
    sv.real_joints = m.kin.jointPositions(m.q_real);
    for (size_t i = 0; i < sv.real_joints.size(); ++i)
      sv.show_real = sv.show_real || (sv.real_joints[i] - sv.arm_joints[i]).norm() > kGhostShowM;
  }
  Pose target;
  if (feed.hand_target.read(target)) {
    sv.show_target = true;
    sv.target = target.p;
  }
  // The contact: where the displayed tool point meets the cell, with the measured force.
  const Vec3 tip = sv.arm_joints[5];
  Contact contact;
  if (sphereContact(m.cell, tip, kContactShowM + m.profile.world.tip_radius_m, contact) ||
      live.ft_force_base_N.norm() > 0.05) {
    sv.show_contact = true;
    sv.contact_point = contact.box >= 0 ? contact.point_base : tip;
    sv.force_N = live.ft_force_base_N;
  }
  sv.busy = m.have_status && m.status.sync.busy;
  // The local model's surface, as the force is rendered from it.
  sv.show_model = m.have_status && m.status.architecture == ControlArchitecture::kLocalModel;
  if (sv.show_model) {
    // Drawn under the tool: the plane's point nearest the displayed tool point.
    const Vec3& n = m.status.model_normal;
    sv.model_point = tip - n.dot(tip - m.status.model_point) * n;
    sv.model_normal = n;
    sv.model_confidence = m.status.model_confidence;
  }
  const Rect g = m.toGl(layout_.scene);
  m.scene->draw(sv, m.view, g.x, g.y, g.w, g.h);
  ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());

  if (capture_requested_ || !m.screenshot_path.empty()) {
    const int fb_w = m.fb_w;
    const int fb_h = m.fb_h;
    capture_.resize(static_cast<size_t>(fb_w) * fb_h * 3);
    std::vector<uint8_t> up(capture_.size());
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadBuffer(GL_BACK);
    glReadPixels(0, 0, fb_w, fb_h, GL_RGB, GL_UNSIGNED_BYTE, up.data());
    const size_t row = static_cast<size_t>(fb_w) * 3;
    for (int y = 0; y < fb_h; ++y)
      std::copy_n(up.data() + static_cast<size_t>(fb_h - 1 - y) * row, row,
                  capture_.data() + static_cast<size_t>(y) * row);
    capture_requested_ = false;
    if (!m.screenshot_path.empty()) {
      const std::string path = std::move(m.screenshot_path);
      m.screenshot_path.clear();
      try {
        writeImage(path, fb_w, fb_h, capture_);
        screenshot_written_ = true;
      } catch (const Error& e) {
        screenshot_error_ = e.what();
      }
    }
  }
  glfwSwapBuffers(m.window);
  const int64_t t_swap = nowNs();
  m.draw_ns.record(t_swap - t0);
  if (m.last_swap_ns) m.frame_interval_ns.record(t_swap - m.last_swap_ns);
  m.last_swap_ns = t_swap;
  ++m.frames;
  // Capture (slave clock, translated with the clock offset) to the swap that first showed it.
  if (m.pending_capture_ns && m.have_status && m.status.clock_synced) {
    m.video_to_screen_ns.record(
        t_swap - (m.pending_capture_ns - static_cast<int64_t>(m.status.clock_offset_ms * 1e6)));
  }
  m.pending_capture_ns = 0;

  m.pace();
  return true;
}

// Frames on a fixed schedule; a late frame starts the schedule again from now.
void OperatorWindow::Impl::pace() {
  if (options.fps <= 0) return;
  const int64_t period = static_cast<int64_t>(1e9 / options.fps);
  const int64_t now = nowNs();
  next_frame_ns = next_frame_ns ? next_frame_ns + period : now + period;
  if (next_frame_ns > now) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(next_frame_ns - now));
  } else {
    next_frame_ns = now;
  }
}

nlohmann::json OperatorWindow::metrics() const {
  const Impl& m = *impl_;
  const HistogramSnapshot iv = m.frame_interval_ns.snapshot();
  const double p50 = iv.percentile(50);
  return {
      {"frames", m.frames},
      {"fps_median", p50 > 0 ? 1e9 / p50 : 0.0},
      {"fps_target", m.options.fps},
      {"frame_interval_ms", histogramJson(iv, 1e6)},
      {"draw_ms", histogramJson(m.draw_ns.snapshot(), 1e6)},
      {"video_frames_shown", m.video_frames_shown},
      {"video_to_screen_ms", histogramJson(m.video_to_screen_ns.snapshot(), 1e6)},
      {"camera_clicks", m.camera_clicks},
      {"estop_engage_requests", m.estop_engage_requests},
      {"estop_clear_requests", m.estop_clear_requests},
      {"width", m.options.width},
      {"height", m.options.height},
      {"renderer", m.renderer},
  };
}

}  // namespace tele::gui
