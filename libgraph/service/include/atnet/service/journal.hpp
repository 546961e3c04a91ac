/// @file
/// @brief An append-only journal of records on disk, for the map service's durability.
///
/// One record per line: the FNV-1a 64 hash of its text in 16 hex digits, a space, the text
/// (one line of JSON). `append` writes the whole line with one write() and returns once
/// fdatasync() has put it on disk. The first record is a header saying what the journal is
/// about (the map and its file); opening a journal with another header is an Error, so a
/// journal is never replayed over the wrong base. A last line cut short by a crash (no newline,
/// or a hash that does not match) was never acknowledged: it is dropped, and said so. A bad
/// line before the last is damage, not a crash: an Error naming the file and line, and the
/// journal is left as it is. A journal is held (flock) by the one process that opened it.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>
#include <string>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet::service {

class Journal {
 public:
  struct Opened;
  /// Opens (or creates, with `header`) the journal at `path` and reads its records.
  static Expected<Opened> open(const std::string& path, const std::string& header);

  /// Appends one record (a single line of text) and syncs it to disk.
  Status append(const std::string& record);

  const std::string& path() const { return path_; }

  Journal(Journal&& other) noexcept;
  Journal& operator=(Journal&& other) noexcept;
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  ~Journal();

 private:
  Journal(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  std::string path_;
  int fd_ = -1;
};

struct Journal::Opened {
  Journal journal;
  std::vector<std::string> records;  ///< after the header, in the order appended
  std::optional<std::string> dropped;  ///< what was dropped from the end, when something was
};

/// FNV-1a, 64 bits (the journal's line check; also a file's fingerprint).
std::uint64_t fnv1a(std::string_view text);

}  // namespace atnet::service
