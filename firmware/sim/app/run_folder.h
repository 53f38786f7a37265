// The run folder's file system side: directories, and FILE* handles that
// close themselves (also when an exception unwinds past them).
#pragma once
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

namespace cbla::sim {

// Creates `path` and its parents; throws std::runtime_error if it is not a
// directory afterwards.
void make_dir(const std::string& path);

// An open C stream, closed by the destructor. Empty (false) if it could not
// be opened. Header-only: the suites use it through file_config_store.h.
class File {
 public:
  File() = default;
  // fopen(path, mode); check with `if (file)`.
  static File open(const std::string& path, const char* mode) { return File(std::fopen(path.c_str(), mode)); }
  // A new file for writing; throws std::runtime_error("cannot write PATH").
  static File create(const std::string& path) {
    File f = open(path, "w");
    if (!f) throw std::runtime_error("cannot write " + path);
    return f;
  }

  explicit operator bool() const { return handle_ != nullptr; }
  std::FILE* get() const { return handle_.get(); }
  // Closes now (the destructor would, without a result); false if the
  // stream could not be flushed or closed.
  [[nodiscard]] bool close() {
    std::FILE* f = handle_.release();
    return f == nullptr || std::fclose(f) == 0;
  }

 private:
  struct Closer {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  explicit File(std::FILE* f) : handle_(f) {}
  std::unique_ptr<std::FILE, Closer> handle_;
};

}  // namespace cbla::sim
