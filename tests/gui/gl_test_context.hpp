// A hidden GLFW window with a current OpenGL 3.3 core context, for GUI tests. Run the test
// under xvfb-run (the X server) with LIBGL_ALWAYS_SOFTWARE=1 (Mesa's llvmpipe); render into a
// framebuffer object of your own, a hidden window's default framebuffer holds no defined pixels.
//
//   tele::test::GlContext ctx(640, 480);  // throws std::runtime_error when there is no context
//   ... GL calls ...
//
// GLFW is initialised by the first context and terminated at exit, not per context.
#pragma once

#include <epoxy/gl.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include <stdexcept>
#include <string>

namespace tele::test {

class GlContext {
 public:
  // Makes the new window's context current on this thread. Throws, with GLFW's reason, when
  // GLFW or the window fails, so that a test without a display fails instead of skipping.
  GlContext(int width, int height) {
    initGlfwOnce();
    glfwDefaultWindowHints();
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
    glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
    glfwWindowHint(GLFW_VISIBLE, GLFW_FALSE);
    window_ = glfwCreateWindow(width, height, "tele test", nullptr, nullptr);
    if (window_ == nullptr) {
      throw std::runtime_error("no OpenGL 3.3 core context (" + lastError() + ")");
    }
    glfwMakeContextCurrent(window_);
  }
  ~GlContext() { glfwDestroyWindow(window_); }
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  [[nodiscard]] GLFWwindow* window() const noexcept { return window_; }

 private:
  // GLFW stays initialised from the first context to the end of the process: terminating it
  // closes the X connection, and Xvfb resets when its last client leaves, refusing connections
  // for a moment, so the next test's context would fail to open.
  static void initGlfwOnce() {
    struct Glfw {
      Glfw() : ok(glfwInit() == GLFW_TRUE), reason(ok ? "" : lastError()) {}
      ~Glfw() {
        if (ok) glfwTerminate();
      }
      bool ok;
      std::string reason;
    };
    static const Glfw glfw;
    if (!glfw.ok) {
      throw std::runtime_error("GLFW init failed (" + glfw.reason + "); run under xvfb-run");
    }
  }

  static std::string lastError() {
    const char* description = nullptr;
    glfwGetError(&description);
    return description != nullptr ? description : "no error text from GLFW";
  }

  GLFWwindow* window_ = nullptr;
};

}  // namespace tele::test
