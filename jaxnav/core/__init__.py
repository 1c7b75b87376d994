"""Generic pieces every filter shares: beliefs, models, sigma points, linear algebra."""
