// A small SVG writer for atnet's pictures: world coordinates (y up) mapped onto a page.
#pragma once

#include <Eigen/Core>
#include <string>

namespace atnet::cli {

class Svg {
 public:
  /// The world box [lo, hi] is fitted into a page `width` pixels wide with a margin.
  Svg(Eigen::Vector2d lo, Eigen::Vector2d hi, double width = 900.0);
  void dot(const Eigen::Vector2d& p, double radius_px, const std::string& color,
           double opacity = 1.0);
  void line(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const std::string& color,
            double width_px = 1.0, double opacity = 1.0);
  /// An ellipse with half-axes in world units and the major axis at `angle` (radians, from x).
  void ellipse(const Eigen::Vector2d& c, double half_major, double half_minor, double angle,
               const std::string& color, double width_px = 1.5, const std::string& dash = "");
  void text(const Eigen::Vector2d& p, const std::string& s, double size_px = 12.0,
            const std::string& color = "#333");
  /// Text at page coordinates (pixels from the top left).
  void label(double x_px, double y_px, const std::string& s, double size_px = 13.0);
  /// A scale bar of a round length in the lower left.
  void scale_bar();
  /// A colour bar in the lower right: colour(0) … colour(1), its ends labelled.
  void colour_bar(const std::string& low, const std::string& high, const std::string& caption);
  /// The world width the page shows.
  double world_width() const { return (width_ - 2 * margin_) / scale_; }
  /// The colour scale of colour_bar: blue (0) through yellow to red (1).
  static std::string colour(double t);
  std::string str() const;

 private:
  Eigen::Vector2d page(const Eigen::Vector2d& w) const;
  std::string body_;
  Eigen::Vector2d lo_;
  double scale_, width_, height_, margin_;
};

}  // namespace atnet::cli
